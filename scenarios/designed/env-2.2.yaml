# Env 2.2 — all-to-all traffic between three nodes, jammer present but off.
# Nodes A, B and C on an equilateral triangle of 100 m edges, a jammer at its centre that stays
# inactive. Every node sends and receives a third of the packets, so agents serve three pairs
# at once. Non-jamming behaviours (MB-1, MB-2) do best. MB-3 could only be triggered by busy
# channels (false positives); with carrier sense at -80 dBm no run of 50 steps above -83 dBm occurs here,
# so MB-3 runs exactly as MB-1 (docs/calibration.md). It differs from Env 2.1 only in its
# traffic and from Env 2.3 only in the jammer being off.
name: env-2.2
label: "2.2"
description: nodes on a 100 m triangle, all-to-all traffic, jammer at the centre inactive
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
    jammers_active: []
controller: mb1
