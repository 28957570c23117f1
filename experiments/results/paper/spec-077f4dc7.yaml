maps:
- maps/warehouse.yaml
methods:
- astar-prm
nodes:
- 500
- 1000
- 3000
k:
- 5
- 10
- 20
seeds:
- 0
- 1
- 2
- 3
- 4
- 5
- 6
- 7
- 8
- 9
- 10
- 11
base_seed: 0
heuristics:
- manhattan
radius:
- 0.5
eta:
- 1.0
mu:
- 0.0
corridor_fraction:
- 0.7
corridor_width:
- null
score_weight:
- 0.5
pairs_px: []
pairs_world: []
scen: null
scen_limit: null
options: {}
share_k_compile: false
chunk_size: 256
out: experiments/results/paper
save_paths: true
compile_cache: /tmp/paper_cache2
