"""Design: optimisers over zones, sites and flights, campaign planning, sensitivities and sweeps."""
