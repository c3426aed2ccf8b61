# Env 2.3 — designed to defeat MB-1 and MB-2.
# Env 2.2 with its jammer switched on: a 6 dBm jammer at the triangle's centre whose zone
# (about 44 m radius, where its power exceeds sensitivity − SNIR threshold) covers the centre
# and the middle of every edge but no node. MB-1 and MB-2 keep relaying through the zone and
# lose their links; MB-3 detects the jamming, retreats and stays out.
name: env-2.3
label: "2.3"
description: nodes on a 100 m triangle, all-to-all traffic, 6 dBm jammer at the centre active
steps: 50000
arena: {width: 140, height: 130}
swarm: {size: 8, start: {center: [30, 30], radius: 5}}
nodes:
  - {id: A, position: [20, 20]}
  - {id: B, position: [120, 20]}
  - {id: C, position: [70, 106.603]}
jammers:
  - {id: j1, position: [70, 48.868], power_dbm: 6}
stages:
  - packets: 1000
    # The paper's 33/33/33; percentages within 1 of 100 are accepted.
    traffic: {A: {out: 33, in: 33}, B: {out: 33, in: 33}, C: {out: 33, in: 33}}
    jammers_active: [j1]
controller: mb3
