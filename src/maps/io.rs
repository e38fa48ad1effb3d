//! Reading and writing a maps folder (to be written).
