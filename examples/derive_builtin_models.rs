//! Writes the built-in models, `datasets/models/{hinge,anatomical}{,-lower}.toml`, from
//! `anatomik::model::builtin::derive` — including the anatomical knee's piecewise helical axis
//! table, derived from the Walker et al. (1988) coupling polynomials.
//!
//! ```text
//! cargo run --example derive_builtin_models
//! ```
use anatomik::model::builtin::derive::{Variant, model_text};

fn main() -> std::io::Result<()> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/models");
    std::fs::create_dir_all(&dir)?;
    for (variant, file) in Variant::BUILTIN {
        let path = dir.join(file);
        std::fs::write(&path, model_text(variant))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
