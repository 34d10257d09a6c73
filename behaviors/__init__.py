"""py_trees behaviours wrapping the skills, and mission trees."""
