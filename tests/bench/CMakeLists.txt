# Benchmarks (measured, never asserted). Owned by the hierarchies/traversal work.
