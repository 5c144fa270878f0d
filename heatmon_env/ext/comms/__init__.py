"""What each agent is told without a ground station or over a lossy network
(``communication:``): schema, the network model, the heat consensus, the env hooks."""
