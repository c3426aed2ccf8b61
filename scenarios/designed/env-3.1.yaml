# Env 3.1 — not in R-HGN's training set; no single MB completes it.
# Env 1.3's room with its narrow opening around the source, plus Env 1.2's long thick wall
# between the room and the sink. Passing the opening needs MB-1 or MB-3; getting around the wall
# needs MB-2. Only a swarm that switches behaviour by place can deliver.
name: env-3.1
label: "3.1"
description: Env 1.3's room and opening plus Env 1.2's long 100 dB wall before the sink
steps: 50000
arena: {width: 100, height: 100}
swarm: {size: 8, start: {center: [16, 50], radius: 4}}
nodes:
  - {id: source, position: [20, 50]}
  - {id: sink, position: [85, 50]}
walls:
  - {polyline: [[34, 49.2], [28, 42], [28, 38], [8, 38], [8, 62], [28, 62], [28, 58], [34, 50.8]],
     attenuation_db: 100}
  - {start: [58, 32], end: [58, 68], attenuation_db: 100}
stages:
  - packets: 1000
    traffic: {source: {out: 100}, sink: {in: 100}}
controller: mb1
