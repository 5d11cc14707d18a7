//! `--set key=value` overrides on the parsed TOML table, before validation.

use super::CaseError;

/// Sets a dotted key (`solver.courant`, `wedge.deadrise_deg`,
/// `probe.0.x` for the first `[[probe]]`) to a value written as TOML
/// (`0.1`, `true`, `"free_fall"`, `[0.5, 0.0]`); a bare word is taken as a string.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), CaseError> {
    let fail = |message: String| CaseError::Override {
        assignment: assignment.to_string(),
        message,
    };
    let Some((key, raw)) = assignment.split_once('=') else {
        return Err(fail("expected key=value, e.g. solver.courant=0.1".into()));
    };
    let key = key.trim();
    let raw = raw.trim();
    if key.is_empty() {
        return Err(fail("the key is empty".into()));
    }
    let value = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or(toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let (last, path) = parts.split_last().expect("split yields at least one part");
    let mut current = table;
    for (depth, part) in path.iter().enumerate() {
        let next_is_index = parts
            .get(depth + 1)
            .is_some_and(|p| p.parse::<usize>().is_ok());
        let entry = current
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        current = match entry {
            toml::Value::Table(t) => t,
            toml::Value::Array(items) if next_is_index => {
                return set_in_array(items, &parts[depth + 1..], value).map_err(fail);
            }
            _ => return Err(fail(format!("`{part}` is not a table"))),
        };
    }
    current.insert(last.to_string(), value);
    Ok(())
}

fn set_in_array(
    items: &mut [toml::Value],
    rest: &[&str],
    value: toml::Value,
) -> Result<(), String> {
    let index: usize = rest[0]
        .parse()
        .map_err(|_| format!("`{}` is not an index", rest[0]))?;
    let len = items.len();
    let item = items
        .get_mut(index)
        .ok_or_else(|| format!("index {index} is out of range: there are {len} entries"))?;
    if rest.len() == 1 {
        *item = value;
        return Ok(());
    }
    let toml::Value::Table(t) = item else {
        return Err(format!("entry {index} is not a table"));
    };
    let mut sub = t.clone();
    apply_override(&mut sub, &format!("{}={}", rest[1..].join("."), value))
        .map_err(|e| e.to_string())?;
    *t = sub;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sets_nested_keys_and_array_entries() {
        let mut t: toml::Table = "[solver]\nl0 = 0.01\n[[probe]]\nname = \"a\"\nx = 1.0\n"
            .parse()
            .unwrap();
        apply_override(&mut t, "solver.courant=0.1").unwrap();
        apply_override(&mut t, "probe.0.x = 2.5").unwrap();
        apply_override(&mut t, "wedge.motion=fixed").unwrap();
        assert_eq!(t["solver"]["courant"].as_float(), Some(0.1));
        assert_eq!(t["probe"][0]["x"].as_float(), Some(2.5));
        assert_eq!(t["wedge"]["motion"].as_str(), Some("fixed"));
        assert!(apply_override(&mut t, "nonsense").is_err());
        assert!(apply_override(&mut t, "probe.3.x=1").is_err());
    }
}
