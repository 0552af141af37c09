"""The `safe-hri` console script: it composes the package and the policies (demo, evaluate,
train). It sits above both, so neither `safe_hri_env` nor `policies` imports it."""
