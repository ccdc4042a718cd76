import jax
from hypothesis import settings

jax.config.update("jax_enable_x64", True)

# Deterministic property tests in CI (the same examples every run); run locally with
# HYPOTHESIS_PROFILE=random for fresh examples.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("random", derandomize=False)
settings.load_profile(__import__("os").environ.get("HYPOTHESIS_PROFILE", "ci"))
