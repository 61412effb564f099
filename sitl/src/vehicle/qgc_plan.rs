//! QGroundControl `.plan` missions (JSON), read into the same [`MissionItem`]s as a WPL 110 file
//! ([`super::wpl`]), so that `auv-sitl --mission`, `auvspeed demo --mission` and campaign plans take
//! either and validate them the same way afterwards.
//!
//! What is read: `fileType` = `"Plan"`; `mission.plannedHomePosition` = [lat, lon, alt] becomes item 0
//! (frame 0, MAV_CMD_NAV_WAYPOINT, current), as QGroundControl writes it when it exports a WPL file;
//! `mission.items[i]` of `type` `"SimpleItem"` becomes item i + 1: `command`, `frame`, `params` (7
//! numbers, `null` for NaN as QGroundControl writes an unset yaw), `autoContinue`; `doJumpId`, when
//! present, must be a positive integer, unique (the vehicle flies no DO_JUMP: it is not translated).
//! A `"ComplexItem"` (survey, corridor scan, structure scan) is refused naming the item: QGroundControl
//! expands it into waypoints only when it uploads the mission. Other keys (geoFence, rallyPoints,
//! `Altitude`, `AltitudeMode`, …) are ignored. Every error names the item (`mission.items[3]`) and
//! the field.

use serde_json::Value;

use super::wpl::WplError;
use crate::mission::{MissionItem, deg_to_e7};

fn err(at: impl Into<String>, reason: impl Into<String>) -> WplError {
    WplError::Plan { at: at.into(), reason: reason.into() }
}

fn number(v: &Value, at: &str) -> Result<f64, WplError> {
    v.as_f64().filter(|x| x.is_finite()).ok_or_else(|| err(at, format!("expected a number, found {v}")))
}

fn integer<T: TryFrom<u64>>(v: Option<&Value>, at: &str) -> Result<T, WplError> {
    let v = v.ok_or_else(|| err(at, "missing"))?;
    v.as_u64().and_then(|x| T::try_from(x).ok()).ok_or_else(|| err(at, format!("expected an integer in range, found {v}")))
}

/// Parses the text of a `.plan` file.
pub fn parse_plan(text: &str) -> Result<Vec<MissionItem>, WplError> {
    let root: Value = serde_json::from_str(text).map_err(|e| err("JSON", e.to_string()))?;
    match root.get("fileType").and_then(Value::as_str) {
        Some("Plan") => {}
        Some(t) => return Err(err("fileType", format!("`{t}` is not `Plan`"))),
        None => return Err(err("fileType", "missing: not a QGroundControl .plan file")),
    }
    let mission = root.get("mission").filter(|m| m.is_object()).ok_or_else(|| err("mission", "missing or not an object"))?;
    let home = mission
        .get("plannedHomePosition")
        .and_then(Value::as_array)
        .filter(|a| a.len() == 3)
        .ok_or_else(|| err("mission.plannedHomePosition", "expected [latitude, longitude, altitude]"))?;
    let e7 = |v: f64, at: &str| deg_to_e7(v).ok_or_else(|| err(at, format!("{v} not representable")));
    let hlat = number(&home[0], "mission.plannedHomePosition[0] (latitude)")?;
    let hlon = number(&home[1], "mission.plannedHomePosition[1] (longitude)")?;
    let halt = number(&home[2], "mission.plannedHomePosition[2] (altitude)")?;
    let mut items = vec![MissionItem {
        seq: 0,
        frame: 0,
        command: 16,
        current: true,
        autocontinue: true,
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x: e7(hlat, "mission.plannedHomePosition[0] (latitude)")?,
        y: e7(hlon, "mission.plannedHomePosition[1] (longitude)")?,
        z: halt as f32,
    }];
    let list = mission.get("items").and_then(Value::as_array).ok_or_else(|| err("mission.items", "missing or not an array"))?;
    let mut jump_ids = std::collections::BTreeSet::new();
    for (i, it) in list.iter().enumerate() {
        let at = |field: &str| if field.is_empty() { format!("mission.items[{i}]") } else { format!("mission.items[{i}].{field}") };
        match it.get("type").and_then(Value::as_str) {
            Some("SimpleItem") => {}
            Some("ComplexItem") => {
                let kind = it.get("complexItemType").and_then(Value::as_str).unwrap_or("?");
                return Err(err(
                    at(""),
                    format!(
                        "a ComplexItem (`{kind}`): only SimpleItems are flown; QGroundControl expands a {kind} into waypoints only when it uploads, so upload it from QGroundControl or replace it by its waypoints"
                    ),
                ));
            }
            Some(t) => return Err(err(at("type"), format!("`{t}`: expected SimpleItem"))),
            None => return Err(err(at("type"), "missing")),
        }
        let seq = u16::try_from(i + 1).map_err(|_| err(at(""), "more than 65535 items"))?;
        let command: u16 = integer(it.get("command"), &at("command"))?;
        let frame: u8 = integer(it.get("frame"), &at("frame"))?;
        let autocontinue = match it.get("autoContinue") {
            Some(Value::Bool(b)) => *b,
            Some(v) => return Err(err(at("autoContinue"), format!("expected true or false, found {v}"))),
            None => return Err(err(at("autoContinue"), "missing")),
        };
        if let Some(j) = it.get("doJumpId") {
            let id: u32 = integer(Some(j), &at("doJumpId"))?;
            if id == 0 || !jump_ids.insert(id) {
                return Err(err(at("doJumpId"), format!("{id}: expected a positive id used once")));
            }
        }
        let params = it.get("params").and_then(Value::as_array).filter(|p| p.len() == 7);
        let params = params.ok_or_else(|| err(at("params"), "expected an array of 7 numbers (null for NaN)"))?;
        let p = |k: usize| -> Result<f64, WplError> {
            match &params[k] {
                Value::Null => Ok(f64::NAN),
                v => v.as_f64().ok_or_else(|| err(at(&format!("params[{k}]")), format!("expected a number or null, found {v}"))),
            }
        };
        let coord = |k: usize, name: &str| -> Result<f64, WplError> {
            let v = p(k)?;
            if v.is_finite() { Ok(v) } else { Err(err(at(&format!("params[{k}] ({name})")), "not a number")) }
        };
        items.push(MissionItem {
            seq,
            frame,
            command,
            current: false,
            autocontinue,
            param1: p(0)? as f32,
            param2: p(1)? as f32,
            param3: p(2)? as f32,
            param4: p(3)? as f32,
            x: e7(coord(4, "latitude")?, &at("params[4] (latitude)"))?,
            y: e7(coord(5, "longitude")?, &at("params[5] (longitude)"))?,
            z: coord(6, "altitude")? as f32,
        });
    }
    Ok(items)
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLAN: &str = r#"{"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
      "mission": {"version": 2, "firmwareType": 12, "vehicleType": 12, "plannedHomePosition": [36.8, -121.9, 0],
        "items": [
          {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true, "doJumpId": 1,
           "params": [0, 0, 0, null, 36.80090111, -121.9, -170], "Altitude": -170, "AltitudeMode": 1}
        ]},
      "geoFence": {"circles": [], "polygons": [], "version": 2}, "rallyPoints": {"points": [], "version": 2}}"#;

    #[test]
    fn reads_home_and_simple_items() {
        let items = parse_plan(PLAN).unwrap();
        assert_eq!(items.len(), 2);
        assert!(items[0].current && items[0].frame == 0 && items[0].x == 368_000_000 && items[0].y == -1_219_000_000);
        let w = &items[1];
        assert_eq!((w.seq, w.frame, w.command, w.current, w.autocontinue), (1, 3, 16, false, true));
        assert_eq!((w.x, w.z), (368_009_011, -170.0));
        assert!(w.param4.is_nan(), "null is NaN");
    }

    /// The shipped ADCP/SSS mission as .plan (generated from the .waypoints: every number the same
    /// decimal text) gives the same items, field by field.
    #[test]
    fn the_shipped_plan_and_waypoints_give_the_same_items() {
        let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../params/missions"));
        let wpl = crate::vehicle::wpl::load_mission(&dir.join("adcp_sss.waypoints")).unwrap();
        let plan = crate::vehicle::wpl::load_mission(&dir.join("adcp_sss.plan")).unwrap();
        assert_eq!(wpl.len(), 17);
        assert_eq!(plan.len(), wpl.len());
        for (p, w) in plan.iter().zip(&wpl) {
            let f = |i: &MissionItem| (i.seq, i.frame, i.command, i.current, i.autocontinue, i.x, i.y);
            assert_eq!(f(p), f(w), "item {}", w.seq);
            let n = |i: &MissionItem| [i.param1, i.param2, i.param3, i.param4, i.z].map(f32::to_bits);
            assert_eq!(n(p), n(w), "item {} params/z", w.seq);
        }
        assert_eq!(plan, wpl);
    }

    #[test]
    fn a_file_error_names_the_file_then_the_item() {
        let d = std::env::temp_dir().join(format!("auv-sitl-plan-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("bad.plan");
        std::fs::write(&p, PLAN.replace("\"frame\": 3", "\"frame\": 300")).unwrap();
        let e = crate::vehicle::wpl::load_mission(&p).unwrap_err().to_string();
        assert_eq!(e, format!("{}: mission.items[0].frame: expected an integer in range, found 300", p.display()));
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn refusals_name_the_item_and_field() {
        let cases = [
            (
                PLAN.replace("\"SimpleItem\"", "\"ComplexItem\", \"complexItemType\": \"survey\""),
                "mission.items[0]: a ComplexItem (`survey`)",
            ),
            (PLAN.replace("\"Plan\"", "\"GeoFence\""), "fileType: `GeoFence` is not `Plan`"),
            (PLAN.replace("\"command\": 16", "\"command\": -1"), "mission.items[0].command: expected an integer"),
            (PLAN.replace("\"autoContinue\": true", "\"autoContinue\": 1"), "mission.items[0].autoContinue: expected true or false"),
            (PLAN.replace("-121.9, -170]", "-121.9]"), "mission.items[0].params: expected an array of 7"),
            (PLAN.replace("36.80090111", "\"x\""), "mission.items[0].params[4]: expected a number or null"),
            (PLAN.replace("36.80090111", "null"), "mission.items[0].params[4] (latitude): not a number"),
            (PLAN.replace("[36.8, -121.9, 0]", "[36.8]"), "mission.plannedHomePosition: expected"),
            (PLAN.replace("\"doJumpId\": 1", "\"doJumpId\": 0"), "mission.items[0].doJumpId: 0"),
            (PLAN[..40].to_string(), "JSON: "),
        ];
        for (text, want) in cases {
            let e = parse_plan(&text).unwrap_err().to_string();
            assert!(e.starts_with(want), "{e}\n  wanted {want}");
        }
    }
}
