use std::fmt::Display;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde_yaml_ng::Value;

use crate::error::ConfigError;

/// The syntax of a configuration file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// YAML (our configs: scenes, training and rollout runs).
    Yaml,
    /// JSON (dataset metadata), parsed correctly rounded (serde_json's `float_roundtrip`).
    Json,
}

impl Format {
    /// JSON for a `.json` file, YAML otherwise.
    pub fn of(path: &Path) -> Self {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("json") => Self::Json,
            _ => Self::Yaml,
        }
    }
}

/// A value that is well typed but impossible: the dotted key, the value as written, and
/// why. [`load`] and [`parse`] add the file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Invalid {
    /// Dotted path of the key (`fluid.viscosity`, `box[1]`).
    pub key: String,
    /// The value as written.
    pub value: String,
    /// Why it is impossible.
    pub reason: String,
}

impl Invalid {
    /// An invalid `key` = `value`.
    pub fn new(key: impl Into<String>, value: impl Display, reason: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// `Ok` when `ok`, else the invalid `key` = `value`.
    ///
    /// # Errors
    /// When `ok` is false.
    pub fn check(
        ok: bool,
        key: impl Into<String>,
        value: impl Display,
        reason: impl Into<String>,
    ) -> Result<(), Self> {
        if ok {
            Ok(())
        } else {
            Err(Self::new(key, value, reason))
        }
    }

    /// `value` must be finite and `> 0`.
    ///
    /// # Errors
    /// When it is not.
    pub fn positive(key: impl Into<String>, value: f64) -> Result<(), Self> {
        Self::check(
            value.is_finite() && value > 0.0,
            key,
            value,
            "must be a finite number > 0",
        )
    }

    /// `value` must be finite and `>= 0`.
    ///
    /// # Errors
    /// When it is not.
    pub fn non_negative(key: impl Into<String>, value: f64) -> Result<(), Self> {
        Self::check(
            value.is_finite() && value >= 0.0,
            key,
            value,
            "must be finite and >= 0",
        )
    }

    /// `value` must be finite.
    ///
    /// # Errors
    /// When it is not.
    pub fn finite(key: impl Into<String>, value: f64) -> Result<(), Self> {
        Self::check(value.is_finite(), key, value, "must be finite")
    }

    /// The same error for a key inside `prefix` (`prefix.key`).
    pub fn within(mut self, prefix: &str) -> Self {
        self.key = if self.key.is_empty() {
            prefix.to_string()
        } else if self.key.starts_with('[') {
            format!("{prefix}{}", self.key)
        } else {
            format!("{prefix}.{}", self.key)
        };
        self
    }

    /// The error in the file `path`.
    pub fn in_file(self, path: &Path) -> ConfigError {
        ConfigError::Value {
            path: path.to_path_buf(),
            key: self.key,
            value: self.value,
            reason: self.reason,
        }
    }
}

/// Checks of values that serde's types cannot express.
pub trait Validate {
    /// `Ok` when every value makes sense.
    ///
    /// # Errors
    /// The first impossible value, with its dotted key.
    fn validate(&self) -> Result<(), Invalid>;
}

/// Reads the configuration file `path`, applies `overrides` (`key=value`, dotted keys,
/// the value parsed as YAML) and validates it. The format follows the file's extension
/// ([`Format::of`]).
///
/// # Errors
/// [`ConfigError::Read`] when the file cannot be read; see [`parse`] for the rest.
pub fn load<T: DeserializeOwned + Validate>(
    path: &Path,
    overrides: &[String],
) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, path, Format::of(path), overrides)
}

/// Parses configuration `text` (named `source` in errors), applies `overrides` and
/// validates the result.
///
/// # Errors
/// [`ConfigError::Syntax`] for invalid syntax, an unknown or missing key or a wrong type
/// (with the dotted key), [`ConfigError::Override`] for a malformed override and
/// [`ConfigError::Value`] for an impossible value.
pub fn parse<T: DeserializeOwned + Validate>(
    text: &str,
    source: &Path,
    format: Format,
    overrides: &[String],
) -> Result<T, ConfigError> {
    let syntax = |key: String, message: String| ConfigError::Syntax {
        path: source.to_path_buf(),
        key,
        message,
    };
    let value: T = match format {
        Format::Json if overrides.is_empty() => {
            let mut de = serde_json::Deserializer::from_str(text);
            let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
                let key = e.path().to_string();
                let inner = e.into_inner();
                let key = if inner.is_syntax() || inner.is_eof() {
                    ".".to_string()
                } else {
                    key
                };
                syntax(key, inner.to_string())
            })?;
            de.end().map_err(|e| syntax(".".into(), e.to_string()))?;
            value
        }
        Format::Json => {
            let json: serde_json::Value =
                serde_json::from_str(text).map_err(|e| syntax(".".into(), e.to_string()))?;
            let mut doc =
                serde_yaml_ng::to_value(json).map_err(|e| syntax(".".into(), e.to_string()))?;
            for assignment in overrides {
                apply_override(&mut doc, assignment)?;
            }
            from_yaml_value(doc, source)?
        }
        Format::Yaml => {
            let mut doc: Value =
                serde_yaml_ng::from_str(text).map_err(|e| syntax(".".into(), e.to_string()))?;
            for assignment in overrides {
                apply_override(&mut doc, assignment)?;
            }
            from_yaml_value(doc, source)?
        }
    };
    value.validate().map_err(|e| e.in_file(source))?;
    Ok(value)
}

fn from_yaml_value<T: DeserializeOwned>(doc: Value, source: &Path) -> Result<T, ConfigError> {
    serde_path_to_error::deserialize(doc).map_err(|e| ConfigError::Syntax {
        path: source.to_path_buf(),
        key: e.path().to_string(),
        message: e.into_inner().to_string(),
    })
}

/// Sets `a.b.c = value` in a YAML document; the value is parsed as YAML (`2`, `f32`,
/// `[1.0, 2.0]`, `{}`, `null`). Creates missing intermediate mappings, so a misspelt key
/// still fails when the typed config is parsed (unknown key).
///
/// # Errors
/// [`ConfigError::Override`] without `=`, with an empty key or key part, a value that is
/// not YAML, or a key that goes through a value that is not a mapping.
pub fn apply_override(doc: &mut Value, assignment: &str) -> Result<(), ConfigError> {
    let err = |reason: &str| ConfigError::Override {
        assignment: assignment.to_string(),
        reason: reason.to_string(),
    };
    let (key, raw) = assignment
        .split_once('=')
        .ok_or_else(|| err("expected key=value"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(err("empty key"));
    }
    let value: Value = serde_yaml_ng::from_str(raw.trim())
        .map_err(|e| err(&format!("value is not valid YAML: {e}")))?;
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = doc;
    for (i, part) in parts.iter().enumerate() {
        if node.is_null() {
            *node = Value::Mapping(Default::default());
        }
        let Value::Mapping(map) = node else {
            return Err(err(&format!("`{}` is not a mapping", parts[..i].join("."))));
        };
        let k = Value::String((*part).to_string());
        if i + 1 == parts.len() {
            map.insert(k, value);
            return Ok(());
        }
        node = map.entry(k).or_insert(Value::Null);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        rate: f64,
        #[serde(default)]
        name: Option<String>,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Doc {
        steps: u64,
        inner: Inner,
        #[serde(default)]
        list: Vec<f64>,
    }

    impl Validate for Doc {
        fn validate(&self) -> Result<(), Invalid> {
            Invalid::positive("rate", self.inner.rate).map_err(|e| e.within("inner"))?;
            for (i, x) in self.list.iter().enumerate() {
                Invalid::finite(format!("[{i}]"), *x).map_err(|e| e.within("list"))?;
            }
            Ok(())
        }
    }

    const DOC: &str = "steps: 3\ninner: { rate: 0.5 }\n";

    fn yaml(text: &str, overrides: &[&str]) -> Result<Doc, ConfigError> {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        parse(text, Path::new("doc.yaml"), Format::Yaml, &o)
    }

    #[test]
    fn overrides_set_nested_keys_and_create_mappings() {
        let d = yaml(
            DOC,
            &["steps=7", "inner.rate=2", "inner.name=x", "list=[1, 2]"],
        )
        .unwrap();
        assert_eq!(d.steps, 7);
        assert_eq!(
            d.inner,
            Inner {
                rate: 2.0,
                name: Some("x".into())
            }
        );
        assert_eq!(d.list, vec![1.0, 2.0]);
    }

    #[test]
    fn errors_name_the_file_the_key_and_the_value() {
        let e = yaml(DOC, &["inner.rat=1"]).unwrap_err();
        assert!(
            matches!(&e, ConfigError::Syntax { key, .. } if key == "inner.rat"),
            "{e}"
        );
        assert!(
            e.to_string().contains("doc.yaml") && e.to_string().contains("rat"),
            "{e}"
        );
        let e = yaml(DOC, &["steps=many"]).unwrap_err();
        assert_eq!(e.key(), Some("steps"), "{e}");
        let e = yaml(DOC, &["inner.rate=-1"]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "doc.yaml: key `inner.rate` = -1: must be a finite number > 0"
        );
        let e = yaml(DOC, &["list=[1, .nan]"]).unwrap_err();
        assert_eq!(e.key(), Some("list[1]"), "{e}");
        let e = yaml("steps: [", &[]).unwrap_err();
        assert!(matches!(e, ConfigError::Syntax { .. }), "{e}");
    }

    #[test]
    fn malformed_overrides_are_errors() {
        for ov in ["steps", "=3", "a..b=1", "steps=[1", "steps.x=1"] {
            assert!(
                matches!(yaml(DOC, &[ov]), Err(ConfigError::Override { .. })),
                "{ov}"
            );
        }
    }

    #[test]
    fn json_parses_correctly_rounded_with_and_without_overrides() {
        // 0.1 + one ulp: a parser that is not correctly rounded can land on 0.1
        let text = r#"{"steps": 1, "inner": {"rate": 0.10000000000000002}}"#;
        let d: Doc = parse(text, Path::new("m.json"), Format::Json, &[]).unwrap();
        assert_eq!(d.inner.rate.to_bits(), 0.1f64.to_bits() + 1);
        let d: Doc = parse(text, Path::new("m.json"), Format::Json, &["steps=2".into()]).unwrap();
        assert_eq!((d.steps, d.inner.rate.to_bits()), (2, 0.1f64.to_bits() + 1));
        let e =
            parse::<Doc>(r#"{"steps": 1}"#, Path::new("m.json"), Format::Json, &[]).unwrap_err();
        assert!(
            e.to_string().contains("m.json") && e.to_string().contains("inner"),
            "{e}"
        );
        let e = parse::<Doc>("{", Path::new("m.json"), Format::Json, &[]).unwrap_err();
        assert_eq!(e.key(), Some("."), "{e}");
        assert_eq!(Format::of(Path::new("a/metadata.JSON")), Format::Json);
        assert_eq!(Format::of(Path::new("a/scene.yaml")), Format::Yaml);
    }

    #[test]
    fn a_missing_file_names_it() {
        let e = load::<Doc>(Path::new("/nonexistent/doc.yaml"), &[]).unwrap_err();
        assert!(matches!(e, ConfigError::Read { .. }));
        assert!(e.to_string().contains("/nonexistent/doc.yaml"), "{e}");
    }
}
