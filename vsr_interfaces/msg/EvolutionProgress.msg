# One generation of an evolutionary run: the history.csv row.
uint32 generation
uint32 total_generations
uint32 evaluations
float64 best
float64 median
float64 mean
float64 worst
float64 best_vx_pre     # NaN when the run does not prune
float64 best_vx_post    # NaN when the run does not prune
string best_terrain
float64 wall_s
