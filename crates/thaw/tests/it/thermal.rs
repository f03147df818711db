//! Integration tests: thermal.
