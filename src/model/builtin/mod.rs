//! The built-in models, compiled in from `datasets/models/`.

pub mod derive;
pub mod lumbopelvic;
pub mod rhythm;
pub mod upper;

use super::{Figure, ModelError, ModelFile, ModelWarning};

/// Names of the built-in models: the whole-body `anatomical` and `hinge`, and their lower
/// bodies alone, `anatomical-lower` and `hinge-lower`.
pub const BUILTIN_MODELS: [&str; 4] = ["anatomical", "hinge", "anatomical-lower", "hinge-lower"];

/// The TOML source of a built-in model.
pub fn builtin_source(name: &str) -> Option<&'static str> {
    match name {
        "anatomical" => Some(include_str!("../../../datasets/models/anatomical.toml")),
        "hinge" => Some(include_str!("../../../datasets/models/hinge.toml")),
        "anatomical-lower" => Some(include_str!(
            "../../../datasets/models/anatomical-lower.toml"
        )),
        "hinge-lower" => Some(include_str!("../../../datasets/models/hinge-lower.toml")),
        _ => None,
    }
}

impl Figure {
    /// A built-in model: `"anatomical"`, `"hinge"` (whole body), `"anatomical-lower"` or
    /// `"hinge-lower"`.
    ///
    /// ```
    /// let hinge = anatomik::model::Figure::builtin("hinge").unwrap();
    /// assert_eq!(hinge.name(), "hinge");
    /// ```
    ///
    /// # Errors
    /// [`ModelError::Invalid`] for an unknown name.
    pub fn builtin(name: &str) -> Result<Figure, ModelError> {
        Figure::builtin_with_warnings(name).map(|(f, _)| f)
    }

    /// A built-in model with the loader's warnings.
    ///
    /// # Errors
    /// [`ModelError::Invalid`] for an unknown name.
    pub fn builtin_with_warnings(name: &str) -> Result<(Figure, Vec<ModelWarning>), ModelError> {
        let src = builtin_source(name).ok_or_else(|| ModelError::Invalid {
            path: format!("<builtin {name}>"),
            element: "model".into(),
            reason: format!(
                "no built-in model named {name:?} (built-in: {})",
                BUILTIN_MODELS.join(", ")
            ),
        })?;
        let path = format!("<builtin {name}>");
        ModelFile::parse(src, &path)?.build(&path)
    }
}
