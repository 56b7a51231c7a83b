//! Parameters given as a JSON subset over a base set: the CLI's `--params` file over a preset's
//! parameters, and the API's bodies (`POST /sessions` `params`, reset `params`, `PATCH
//! .../params`) over a preset's or a session's. This is the one place such documents are merged.
//!
//! A document may name a material (`"material": "honey_20c"`, one of [`Material::ALL`]). It is
//! applied first, over the base (it sets `rest_density` and `viscosity`); every other field of
//! the document then overrides it, whatever the order of the keys, so
//! `{"viscosity": 40, "material": "honey_20c"}` is honey's density with a viscosity of 40 Pa·s.

use serde_json::{Map, Value};

use pbf_sim::{Material, SimError, SimParams};

/// The key of a parameter document that names a material; not a `SimParams` field.
pub const MATERIAL_KEY: &str = "material";

/// Why a parameter document was refused.
#[derive(Debug, thiserror::Error)]
pub enum OverrideError {
    /// The document is not a JSON object.
    #[error("parameters must be a JSON object of field names and values")]
    NotAnObject,
    /// A field is not a parameter.
    #[error("unknown parameter {field:?}: known parameters are {known}")]
    Unknown {
        /// The unknown name.
        field: String,
        /// The parameter names, comma separated.
        known: String,
    },
    /// A field's value has the wrong type.
    #[error("{field}: {message}")]
    WrongType {
        /// The field.
        field: String,
        /// What serde expected.
        message: String,
    },
    /// The merged parameters are out of range.
    #[error(transparent)]
    Invalid(#[from] SimError),
}

impl OverrideError {
    /// The offending field, when there is one.
    pub fn field(&self) -> Option<&str> {
        match self {
            OverrideError::NotAnObject => None,
            OverrideError::Unknown { field, .. } | OverrideError::WrongType { field, .. } => {
                Some(field)
            }
            OverrideError::Invalid(e) => Some(e.field()),
        }
    }
}

/// `base` with the material of `overrides` (if it names one) and then its other fields
/// replaced, validated. An unknown material is [`SimError::UnknownMaterial`] (inside
/// [`OverrideError::Invalid`], field `material`); a material that is not a string is
/// [`OverrideError::WrongType`] naming `material`.
pub fn apply(base: &SimParams, overrides: &Value) -> Result<SimParams, OverrideError> {
    let Value::Object(fields) = overrides else {
        return Err(OverrideError::NotAnObject);
    };
    let material_base;
    let base = match fields.get(MATERIAL_KEY) {
        None => base,
        Some(Value::String(name)) => {
            material_base = Material::from_name(name)?.apply(base);
            &material_base
        }
        Some(other) => {
            return Err(OverrideError::WrongType {
                field: MATERIAL_KEY.to_string(),
                message: format!(
                    "expected a material name (one of {}), got {other}",
                    Material::names()
                ),
            })
        }
    };
    let mut merged = as_object(base);
    for (name, value) in fields {
        if name == MATERIAL_KEY {
            continue;
        }
        if !merged.contains_key(name) {
            let mut known: Vec<&str> = merged.keys().map(String::as_str).collect();
            known.push(MATERIAL_KEY);
            return Err(OverrideError::Unknown {
                field: name.clone(),
                known: known.join(", "),
            });
        }
        // Try each field alone over the base, so a type error names its field.
        let mut single = as_object(base);
        single.insert(name.clone(), value.clone());
        serde_json::from_value::<SimParams>(Value::Object(single)).map_err(|e| {
            OverrideError::WrongType {
                field: name.clone(),
                message: e.to_string(),
            }
        })?;
        merged.insert(name.clone(), value.clone());
    }
    let params: SimParams =
        serde_json::from_value(Value::Object(merged)).map_err(|e| OverrideError::WrongType {
            field: String::new(),
            message: e.to_string(),
        })?;
    params.validate()?;
    Ok(params)
}

fn as_object(params: &SimParams) -> Map<String, Value> {
    match serde_json::to_value(params) {
        Ok(Value::Object(map)) => map,
        _ => unreachable!("SimParams serialises to a JSON object"),
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    #[test]
    fn fields_override_the_base() {
        let base = SimParams::default();
        let params = apply(&base, &json!({"iterations": 4, "gravity": [0, -5, 0]})).unwrap();
        assert_eq!(params.iterations, 4);
        assert_eq!(params.gravity, [0.0, -5.0, 0.0]);
        assert_eq!(params.rest_density, base.rest_density);
        assert_eq!(apply(&base, &json!({})).unwrap(), base);
    }

    #[test]
    fn a_material_sets_density_and_viscosity_and_nothing_else() {
        let base = SimParams {
            iterations: 7,
            ..SimParams::default()
        };
        let params = apply(&base, &json!({"material": "honey_30c"})).unwrap();
        assert_eq!(params, Material::Honey30C.apply(&base));
        assert_eq!((params.rest_density, params.viscosity), (1415.0, 6.5));
        assert_eq!(params.iterations, 7);
    }

    #[test]
    fn given_fields_override_the_material_whatever_the_key_order() {
        let base = SimParams::default();
        for document in [
            json!({"material": "honey_20c", "viscosity": 40}),
            json!({"viscosity": 40, "material": "honey_20c"}),
        ] {
            let params = apply(&base, &document).unwrap();
            assert_eq!((params.rest_density, params.viscosity), (1420.0, 40.0));
        }
        // Parsed from text, as the CLI and the API read documents.
        let text: Value =
            serde_json::from_str(r#"{"rest_density": 1300, "material": "water"}"#).unwrap();
        let params = apply(&base, &text).unwrap();
        assert_eq!((params.rest_density, params.viscosity), (1300.0, 0.001));
    }

    #[test]
    fn an_unknown_material_names_the_field_and_the_known_ones() {
        let err = apply(&SimParams::default(), &json!({"material": "treacle"})).unwrap_err();
        assert!(
            matches!(
                err,
                OverrideError::Invalid(SimError::UnknownMaterial { .. })
            ),
            "{err:?}"
        );
        assert_eq!(err.field(), Some("material"));
        let message = err.to_string();
        for name in ["treacle", "honey_20c", "honey_30c", "honey_40c", "water"] {
            assert!(message.contains(name), "{name} missing from {message}");
        }
    }

    #[test]
    fn a_material_that_is_not_a_string_is_a_type_error_naming_it() {
        for value in [json!(3), json!(null), json!(["honey_20c"])] {
            let err = apply(&SimParams::default(), &json!({"material": value})).unwrap_err();
            assert!(matches!(err, OverrideError::WrongType { .. }), "{err:?}");
            assert_eq!(err.field(), Some("material"));
            assert!(err.to_string().contains("honey_20c"), "{err}");
        }
    }

    #[test]
    fn the_merge_is_validated_and_unknown_fields_are_named() {
        let err = apply(
            &SimParams::default(),
            &json!({"material": "honey_20c", "viscosity": -1}),
        )
        .unwrap_err();
        assert_eq!(err.field(), Some("viscosity"));
        let err = apply(&SimParams::default(), &json!({"viscosityy": 1})).unwrap_err();
        assert_eq!(err.field(), Some("viscosityy"));
        assert!(err.to_string().contains("material"), "{err}");
        let err = apply(&SimParams::default(), &json!({"iterations": "four"})).unwrap_err();
        assert_eq!(err.field(), Some("iterations"));
        assert!(matches!(
            apply(&SimParams::default(), &json!([1])),
            Err(OverrideError::NotAnObject)
        ));
    }
}
