# half CommNet, half MLP actors + one centralized critic
name: hybrid
actor: hybrid
critic: centralized
reward: team
