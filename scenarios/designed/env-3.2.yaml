# Env 3.2 — not in R-HGN's training set; spatially mixed.
# Env 2.2's all-to-all traffic with the jammer moved to the midpoint of A and B and switched on
# (−1 dBm: its 36 m zone covers the middle of the A–B edge but no node, 50 m away). The A–C and C–B edges are best served
# by MB-1 (or MB-2); the A–B edge needs MB-3's avoidance.
name: env-3.2
label: "3.2"
description: nodes on a 100 m triangle, all-to-all traffic, jammer active at the midpoint of A and B
steps: 50000
arena: {width: 140, height: 130}
# Calibrated (docs/behaviours.md): 8 agents can serve three 100 m pairs only with ~48 m links.
radio: {sensitivity_dbm: -70, carrier_sense_dbm: -80}
swarm: {size: 8, start: {center: [30, 30], radius: 5}}
nodes:
  - {id: A, position: [20, 20]}
  - {id: B, position: [120, 20]}
  - {id: C, position: [70, 106.603]}
jammers:
  - {id: j1, position: [70, 20], power_dbm: -1}
stages:
  - packets: 1000
    traffic: {A: {out: 33, in: 33}, B: {out: 33, in: 33}, C: {out: 33, in: 33}}
    jammers_active: [j1]
controller: mb1
