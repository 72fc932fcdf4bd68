"""hapgen code generation: spec JSON -> C (jinja2) and CasADi, with a staleness manifest."""

__version__ = "0.1.0"
GENERATOR = "hapgen"
