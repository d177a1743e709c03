"""Sites (buildings) and who belongs to them with which role."""
