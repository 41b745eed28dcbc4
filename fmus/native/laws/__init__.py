"""One module per law family: ``source(law_class, params, vr) -> components.Source``."""
