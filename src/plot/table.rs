//! The reflectance-table plot (to be written).
