return {name = "noisy_norule", integrator = {step_limit_diverges = false}}
