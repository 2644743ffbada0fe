"""Monte Carlo campaigns: a spec of dispersed parameters, one draw stream per run, the single case, results."""
