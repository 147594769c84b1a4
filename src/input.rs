//! What every TOML input (a scene with its `--set` overrides, a material card) is checked for
//! before it is typed: numbers that are not finite (issue 36: non-finite numbers are refused
//! in every key, not key by key), named by their dotted key.

/// The first number under `value` (at dotted key `key`) that is NaN, or infinite where its key
/// is not one of `infinite_ok`, with its key (array entries as `key[i]`).
pub fn non_finite(value: &toml::Value, key: &str, infinite_ok: &[&str]) -> Option<(String, f64)> {
    match value {
        toml::Value::Float(f) if f.is_nan() || (f.is_infinite() && !infinite_ok.contains(&key)) => {
            Some((key.to_owned(), *f))
        }
        toml::Value::Table(t) => t.iter().find_map(|(k, v)| {
            let key = if key.is_empty() {
                k.clone()
            } else {
                format!("{key}.{k}")
            };
            non_finite(v, &key, infinite_ok)
        }),
        toml::Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, v)| non_finite(v, &format!("{key}[{i}]"), infinite_ok)),
        _ => None,
    }
}

/// What is said of a number that is not finite.
pub fn not_finite_message(key: &str, v: f64) -> String {
    format!("{key} is {v}: every number must be finite")
}
