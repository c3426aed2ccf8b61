# Env 2.3 — designed to defeat MB-1 and MB-2.
# Env 2.2 with its jammer switched on: a −1 dBm jammer at the triangle's centre whose zone
# (about 36 m radius, where its power exceeds sensitivity − SNIR threshold = −80 dBm) covers the
# centre and the middle of every edge (29 m from it) but no node (58 m). MB-1 and MB-2 keep relaying through the zone and
# lose their links; MB-3 detects the jamming, retreats and stays out. The zone is also where the
# -80 dBm carrier sense finds the channel busy for ever, so chains must bow around it: MB-3
# detects 3 dB outside that edge (-83 dBm) and completes 19 of 20 seeds; MB-1 and MB-2
# complete none (docs/calibration.md).
name: env-2.3
label: "2.3"
description: nodes on a 100 m triangle, all-to-all traffic, −1 dBm jammer at the centre active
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
  - {id: j1, position: [70, 48.868], power_dbm: -1}
stages:
  - packets: 1000
    # The paper's 33/33/33; percentages within 1 of 100 are accepted.
    traffic: {A: {out: 33, in: 33}, B: {out: 33, in: 33}, C: {out: 33, in: 33}}
    jammers_active: [j1]
controller: mb3
