# The priority weight against outage per class with the radio plan, blocks uncoordinated
# (drawn at random over the band: users of different cells collide, so the classes can trade).
# gcqap-mission sweep docs/examples/sweep-mu-pr-uncoordinated.yaml --results mu-pr --jobs 2
preset: operational
scenario:
  radio_plan:
    assignments: [random]
grid:
  radio.mu_pr: [1, 15, 40, 80]
seeds: 10
oracle: false
