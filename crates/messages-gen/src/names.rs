//! Rust names for DBC names: types in UpperCamelCase, fields in snake_case with the unit as
//! a suffix (`EngineSpeed` in rpm is `engine_speed_rpm`), constants in SHOUTY_SNAKE_CASE.

use heck::{ToShoutySnakeCase, ToSnakeCase, ToUpperCamelCase};

const KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "crate", "dyn", "else", "enum", "extern",
    "false", "fn", "for", "gen", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut",
    "pub", "ref", "return", "self", "Self", "static", "struct", "super", "trait", "true", "type",
    "unsafe", "use", "where", "while", "abstract", "become", "box", "do", "final", "macro",
    "override", "priv", "try", "typeof", "unsized", "virtual", "yield",
];

/// Makes `s` a valid identifier: only ASCII letters, digits and `_`, not starting with a
/// digit (`prefix` is put in front then), not a keyword (a `_` is appended then).
fn identifier(s: &str, prefix: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if out.is_empty() || out.starts_with(|c: char| c.is_ascii_digit()) {
        out.insert_str(0, prefix);
    }
    if KEYWORDS.contains(&out.as_str()) {
        out.push('_');
    }
    out
}

/// A message's struct, an enum, an enum's variant.
pub fn type_name(dbc_name: &str) -> String {
    identifier(&dbc_name.to_upper_camel_case(), "X")
}

/// An associated constant (a signal's metadata) or a network attribute's constant.
pub fn const_name(dbc_name: &str) -> String {
    identifier(&dbc_name.to_shouty_snake_case(), "X")
}

/// The unit as a name suffix: `rpm`, `N m` -> `nm`, `km/h` -> `km_h`, `%` -> `pct`,
/// `degC` -> `degc`; empty for no unit.
pub fn unit_suffix(unit: &str) -> String {
    let mut out = String::new();
    for c in unit.chars() {
        match c {
            '%' => out.push_str("pct"),
            '/' => out.push('_'),
            '°' => out.push_str("deg"),
            'µ' | 'μ' => out.push('u'),
            c if c.is_ascii_alphanumeric() => out.push(c.to_ascii_lowercase()),
            _ => {}
        }
    }
    out.trim_matches('_').to_string()
}

/// A struct field: the signal in snake_case, with its unit unless the name ends with it.
pub fn field_name(signal: &str, unit: &str) -> String {
    let base = signal.to_snake_case();
    let suffix = unit_suffix(unit);
    let name = if suffix.is_empty() || base.ends_with(&format!("_{suffix}")) {
        base
    } else {
        format!("{base}_{suffix}")
    };
    identifier(&name, "x")
}

/// The words of a DBC name, lower case (`SyncStateOdd` -> `sync`, `state`, `odd`).
pub fn words(dbc_name: &str) -> Vec<String> {
    dbc_name
        .to_snake_case()
        .split('_')
        .filter(|w| !w.is_empty())
        .map(str::to_string)
        .collect()
}

/// The name of a value table shared by several signals: the words all their names have,
/// in the first name's order (`SyncStateOdd`, `SyncStateEven` -> `SyncState`; the gear
/// signals -> `Gear`). `None` when they share none.
pub fn common_name(signals: &[&str]) -> Option<String> {
    let all: Vec<Vec<String>> = signals.iter().map(|s| words(s)).collect();
    let first = all.first()?;
    let common: Vec<&String> = first
        .iter()
        .filter(|w| all.iter().all(|ws| ws.contains(w)))
        .collect();
    if common.is_empty() {
        return None;
    }
    let joined: Vec<&str> = common.iter().map(|w| w.as_str()).collect();
    Some(type_name(&joined.join("_")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_rust_conventions_with_units() {
        assert_eq!(type_name("TCU_ClutchCmd"), "TcuClutchCmd");
        assert_eq!(type_name("BENCH_TransSpeeds"), "BenchTransSpeeds");
        assert_eq!(type_name("2ndGear"), "X2ndGear");
        assert_eq!(const_name("ClutchCmd_CRC"), "CLUTCH_CMD_CRC");
        assert_eq!(const_name("DBName"), "DB_NAME");
        assert_eq!(field_name("EngineSpeed", "rpm"), "engine_speed_rpm");
        assert_eq!(
            field_name("EngineTorqueActual", "N m"),
            "engine_torque_actual_nm"
        );
        assert_eq!(field_name("VehicleSpeed", "km/h"), "vehicle_speed_km_h");
        assert_eq!(field_name("PedalPosition", "%"), "pedal_position_pct");
        assert_eq!(field_name("OilTemperature", "degC"), "oil_temperature_degc");
        assert_eq!(
            field_name("Clutch1ForceTarget", "N"),
            "clutch1_force_target_n"
        );
        assert_eq!(field_name("SimTime_s", "s"), "sim_time_s");
        assert_eq!(field_name("DeadlineMisses", ""), "deadline_misses");
        assert_eq!(field_name("Type", ""), "type_");
        assert_eq!(field_name("StepTime", "µs"), "step_time_us");
    }

    #[test]
    fn shared_tables_take_the_common_words() {
        assert_eq!(
            common_name(&["SyncStateOdd", "SyncStateEven"]).as_deref(),
            Some("SyncState")
        );
        let gears = [
            "SyncOddTargetGear",
            "EngagedGearEven",
            "TcuCurrentGear",
            "TcuTargetGear",
        ];
        assert_eq!(common_name(&gears).as_deref(), Some("Gear"));
        assert_eq!(common_name(&["PaddleUp", "BrakeSwitch"]), None);
        assert_eq!(
            common_name(&["TcuShiftPhase"]).as_deref(),
            Some("TcuShiftPhase")
        );
    }
}
