//! Contract module: filled by the stage that writes it.
