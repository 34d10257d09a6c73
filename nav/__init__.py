"""Navigation: occupancy from Gaussians, OMPL planning, standoff goals, path following, exploration."""
