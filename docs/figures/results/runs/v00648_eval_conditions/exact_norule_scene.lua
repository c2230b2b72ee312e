return {name = "exact_norule", integrator = {step_limit_diverges = false}, noise = {socket_pos = 0, socket_rot = 0}}
