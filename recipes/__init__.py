"""The shipped recipes (YAML), installed as package data: `crossgrasp.config.recipe_path` finds them."""
