//! Integration tests: neighbors.
