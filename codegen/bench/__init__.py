"""The benchmark of generated code against independent peers and references."""
