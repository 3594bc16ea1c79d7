//! Model parameters by name in a `[model]` table (`m`, `a[0][1]`, `params.k`): read and set,
//! for the explicit and sampled members of an ensemble.

use super::spec::number;
use crate::error::{Error, Result};

/// The parameter defaults of a model kind that a `[model]` table may leave out.
fn kind_defaults(kind: &str) -> toml::Table {
    match kind {
        "odin" => {
            toml::Table::try_from(crate::models::odin::OdinParams::default()).unwrap_or_default()
        }
        "pendulum" => {
            let d = crate::models::Pendulum::default();
            let mut t = toml::Table::new();
            t.insert("g_over_l".into(), d.g_over_l.into());
            t.insert("damping".into(), d.damping.into());
            t.insert("umax".into(), d.umax.into());
            t
        }
        _ => toml::Table::new(),
    }
}

/// A parameter's path in a `[model]` table: `name`, `name[i]`, `name[i][j]`, `params.name`
/// (for expression models a bare `name` that is not a top-level key means `params.name`).
fn param_path(table: &toml::Table, kind: &str, key: &str) -> (Vec<String>, Vec<usize>) {
    let (head, idx) = match key.find('[') {
        Some(k) => (&key[..k], &key[k..]),
        None => (key, ""),
    };
    let mut path: Vec<String> = head.split('.').map(|s| s.to_string()).collect();
    if kind == "expr" && path.len() == 1 && !table.contains_key(&path[0]) {
        path.insert(0, "params".into());
    }
    let indices = idx
        .split(['[', ']'])
        .filter(|s| !s.is_empty())
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    (path, indices)
}

fn lookup_mut<'a>(
    t: &'a mut toml::Table,
    path: &[String],
    indices: &[usize],
) -> Option<&'a mut toml::Value> {
    let (last, dirs) = path.split_last()?;
    let mut cur = t;
    for d in dirs {
        cur = cur.get_mut(d)?.as_table_mut()?;
    }
    let mut v = cur.get_mut(last)?;
    for &i in indices {
        v = v.as_array_mut()?.get_mut(i)?;
    }
    Some(v)
}

/// The numeric parameters of a `[model]` table (with the kind's defaults) by name, for messages.
fn parameter_names(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in t {
        match v {
            toml::Value::Float(_) | toml::Value::Integer(_) => out.push(format!("{prefix}{k}")),
            toml::Value::Table(s) => parameter_names(s, &format!("{prefix}{k}."), out),
            toml::Value::Array(a) if a.iter().any(|x| x.is_array() || number(x).is_some()) => {
                out.push(format!("{prefix}{k}[..]"))
            }
            _ => {}
        }
    }
}

/// `table` (a `[model]` table) with parameter `key` set to `value` (f64); Err names `field`.
pub fn set_parameter(
    table: &mut toml::Table,
    kind: &str,
    key: &str,
    value: f64,
    field: &str,
) -> Result<()> {
    let mut full = kind_defaults(kind);
    for (k, v) in table.iter() {
        full.insert(k.clone(), v.clone());
    }
    let (path, indices) = param_path(&full, kind, key);
    let is_num = lookup_mut(&mut full, &path, &indices)
        .map(|v| number(v).is_some())
        .unwrap_or(false);
    if !is_num || key == "kind" {
        let mut names = vec![];
        parameter_names(&full, "", &mut names);
        return Err(Error::input(
            field,
            format!(
                "'{key}' is not a numeric parameter of kind = \"{kind}\"; parameters: {}",
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            ),
        ));
    }
    *lookup_mut(&mut full, &path, &indices).expect("checked above") = toml::Value::Float(value);
    // Keep the defaults out of the table unless changed (the model's own checks name them).
    let top = &path[0];
    table.insert(top.clone(), full[top].clone());
    Ok(())
}

/// The value of numeric parameter `key` of a `[model]` table (or its kind's default).
pub fn get_parameter(table: &toml::Table, kind: &str, key: &str, field: &str) -> Result<f64> {
    set_parameter(&mut table.clone(), kind, key, 0.0, field)?;
    let mut full = kind_defaults(kind);
    full.extend(table.clone());
    let (path, indices) = param_path(&full, kind, key);
    Ok(lookup_mut(&mut full, &path, &indices)
        .and_then(|v| number(v))
        .expect("checked by set_parameter"))
}
