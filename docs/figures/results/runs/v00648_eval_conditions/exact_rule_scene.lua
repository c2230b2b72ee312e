return {name = "exact_rule", integrator = {step_limit_diverges = true}, noise = {socket_pos = 0, socket_rot = 0}}
