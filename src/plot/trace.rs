//! The reflectance-trace plot (to be written).
