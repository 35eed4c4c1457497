# Reward rules (reference 7.3.2.1). Effort is rewarded even when therapeutic progress lags; collected
# artifacts are never lost; good performance makes collecting easier, it is not required.
schema: 1

artifacts:            # type: label, points per piece, colour (r, g, b) for icons and 3D models
  shell:  {label: Sea shell,      value: 1, colour: [0.98, 0.86, 0.72]}
  coin:   {label: Gold coin,      value: 2, colour: [1.00, 0.80, 0.10]}
  jade:   {label: Jade figurine,  value: 4, colour: [0.20, 0.85, 0.45]}
  mask:   {label: Sun mask,       value: 8, colour: [1.00, 0.45, 0.10]}

bonus:
  set_size: 5         # every 5 pieces of one type make a set ...
  set_factor: 0.5     # ... worth an extra 50 % of their points

effort:
  min_active_fraction: 0.5   # a game played with at least this much active effort ...
  artifact: shell            # ... yields at least this many artifacts of this type, whatever the score
  min_count: 2

tablets:              # unlocked in order, each needing total points AND pieces of given types
  - {number: 1, points: 3}
  - {number: 2, points: 12, types: {shell: 3}}
  - {number: 3, points: 25, types: {coin: 3}}
  - {number: 4, points: 45, types: {shell: 5, coin: 5}}
  - {number: 5, points: 70, types: {jade: 2}}
  - {number: 6, points: 100, types: {jade: 4, coin: 8}}
  - {number: 7, points: 140, types: {mask: 1}}
  - {number: 8, points: 190, types: {mask: 3, jade: 6}}
  - {number: 9, points: 250, types: {shell: 20, coin: 15, jade: 8, mask: 5}}
