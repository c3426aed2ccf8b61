# Env 1.2 — designed to defeat MB-1 and MB-3.
# A long thick (100 dB) wall stands between source and sink: no link crosses it. MB-1 and MB-3
# pull the chain straight toward the sink and stall against the wall face (their wall repulsion
# never overrides the spacing), so no packet gets through. Only MB-2, which orbits walls, forms
# an arc around the wall's end and connects the two nodes.
name: env-1.2
label: "1.2"
description: source and sink 60 m apart behind a 36 m long 100 dB wall
steps: 50000
arena: {width: 100, height: 100}
swarm: {size: 8, start: {center: [15, 50], radius: 5}}
nodes:
  - {id: source, position: [20, 50]}
  - {id: sink, position: [80, 50]}
walls:
  - {start: [50, 32], end: [50, 68], attenuation_db: 100}
stages:
  - packets: 1000
    traffic: {source: {out: 100}, sink: {in: 100}}
controller: mb2
