# Env 2.1 — one origin, two destinations, jammer present but off.
# Nodes A, B and C on an equilateral triangle of 100 m edges with a jammer at its centre that
# stays inactive. A sends every packet, half to B and half to C. Non-jamming behaviours do best;
# it differs from Env 2.2 only in its traffic, which is what R-HGN must tell apart.
name: env-2.1
label: "2.1"
description: nodes on a 100 m triangle, A sends to B and C, jammer at the centre inactive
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
    traffic: {A: {out: 100}, B: {in: 50}, C: {in: 50}}
    jammers_active: []
controller: mb1
