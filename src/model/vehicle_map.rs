//! Mapping of the vehicle file (crate `vehicle-file`, schema of `params/vehicles/*.toml`) onto the
//! coefficients eq. (2) uses. Only reads; the file's own loader has validated every number.

use super::{ModelCoefficients, ModelError, Strip};

pub(super) fn coefficients_from_vehicle(v: &vehicle_file::VehicleFile) -> Result<ModelCoefficients, ModelError> {
    let l = v.geometry.length_m;
    let n = v.cross_flow.strips;
    if n < 2 {
        return Err(ModelError::Vehicle(format!("cross_flow.strips = {n}: need at least 2 stations")));
    }
    if v.mass.r_g_m[0] != 0.0 || v.mass.r_g_m[1] != 0.0 {
        // eq. (2) and the rigid-body terms below assume x_G = y_G = 0 (true for the NPS AUV)
        return Err(ModelError::Vehicle(format!("mass.r_g_m = {:?}: the observer model supports x_G = y_G = 0 only", v.mass.r_g_m)));
    }
    // stations from −L/2 to +L/2, spacing (and strip length) L/(n − 1), as the file documents
    let dx = l / (n - 1) as f64;
    let strips = (0..n)
        .map(|i| Strip {
            x_m: -l / 2.0 + i as f64 * dx,
            height_m: v.cross_flow.mean_height_m,
            width_m: v.cross_flow.mean_width_m,
            dx_m: dx,
        })
        .collect();
    let (x, y, z, m, nn) = (&v.hydro.x, &v.hydro.y, &v.hydro.z, &v.hydro.m, &v.hydro.n);
    Ok(ModelCoefficients {
        rho_kg_m3: v.environment.rho_kg_m3,
        length_m: l,
        mass_kg: v.mass_kg(),
        z_g_m: v.mass.r_g_m[2],
        iy_kg_m2: v.mass.iy_kg_m2,
        iz_kg_m2: v.mass.iz_kg_m2,
        ixy_kg_m2: v.mass.ixy_kg_m2,
        iyz_kg_m2: v.mass.iyz_kg_m2,
        ixz_kg_m2: v.mass.ixz_kg_m2,
        cdy: v.cross_flow.cdy,
        cdz: v.cross_flow.cdz,
        strips,
        cd0: v.propulsion.cd0,
        x_udot: x.udot,
        y_vdot: y.vdot,
        y_rdot: y.rdot,
        z_wdot: z.wdot,
        z_qdot: z.qdot,
        m_wdot: m.wdot,
        m_qdot: m.qdot,
        n_vdot: nn.vdot,
        n_rdot: nn.rdot,
        x_vv: x.vv,
        x_ww: x.ww,
        x_qq: x.qq,
        x_rr: x.rr,
        x_wq: x.wq,
        x_vr: x.vr,
        x_drdr: x.drdr,
        x_dsds: x.dsds,
        y_v: y.v,
        y_r: y.r,
        y_vq: y.vq,
        y_vw: y.vw,
        y_wr: y.wr,
        y_qr: y.qr,
        y_dr: y.dr,
        z_w: z.w,
        z_q: z.q,
        z_vv: z.vv,
        z_vr: z.vr,
        z_rr: z.rr,
        z_ds: z.ds,
        m_uw: m.uw,
        m_uq: m.uq,
        m_vv: m.vv,
        m_vr: m.vr,
        m_rr: m.rr,
        m_ds: m.ds,
        n_v: nn.v,
        n_r: nn.r,
        n_vq: nn.vq,
        n_vw: nn.vw,
        n_wr: nn.wr,
        n_qr: nn.qr,
        n_dr: nn.dr,
    })
}
