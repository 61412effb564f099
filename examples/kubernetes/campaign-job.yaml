# NOT TESTED: this manifest has never been run on a cluster (the Slurm example is, by
# tests/cluster/slurm.sh; docs/campaign.md §4).
#
# A campaign as a Kubernetes Indexed Job: `completions` shards, `parallelism` of them at a time,
# each pod running shard JOB_COMPLETION_INDEX + 1 of N into a shared volume; then merge:
#
#   kubectl apply -f examples/kubernetes/campaign-job.yaml
#   kubectl wait --for=condition=complete job/auvspeed-campaign --timeout=2h
#   # in a pod with the volume mounted:
#   auvspeed campaign merge /runs/shards/* --out /runs/table2
#
# The image is the repository with `cargo build --release -p auvspeed` done, working directory at
# its root (the plan's paths are relative to it). A pod that is restarted resumes its shard: the
# runs already in its runs.csv are skipped.
apiVersion: batch/v1
kind: Job
metadata:
  name: auvspeed-campaign
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: campaign
          image: registry.example.org/auvspeed:latest
          workingDir: /src/auvspeed
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec target/release/auvspeed campaign params/campaigns/table2.toml --quiet --no-figures
              --shard $((JOB_COMPLETION_INDEX + 1))/8 --jobs 4
              --out /runs/shards/$((JOB_COMPLETION_INDEX + 1))-of-8
          resources:
            requests: { cpu: "4", memory: 1Gi }
            limits: { cpu: "4", memory: 2Gi }
          volumeMounts:
            - { name: runs, mountPath: /runs }
      volumes:
        - name: runs
          persistentVolumeClaim:
            claimName: auvspeed-runs
