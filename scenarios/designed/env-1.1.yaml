# Env 1.1 — designed to defeat MB-2.
# Source and sink 60 m apart with three thin (5 dB) walls across the line between them. Radio
# passes through the walls, so MB-1's straight, evenly spaced chain relays at once; the walls
# are oblique, so agents slide along them instead of stalling. MB-2 reacts to every wall it
# sees by orbiting it and wastes time over-manoeuvring around obstacles that never mattered.
name: env-1.1
label: "1.1"
description: source and sink 60 m apart, three thin 5 dB walls across the line between them
steps: 50000
arena: {width: 100, height: 100}
swarm: {size: 8, start: {center: [15, 50], radius: 5}}
nodes:
  - {id: source, position: [20, 50]}
  - {id: sink, position: [80, 50]}
walls:
  - {start: [30, 45], end: [40, 55], attenuation_db: 5}
  - {start: [45, 55], end: [55, 45], attenuation_db: 5}
  - {start: [60, 45], end: [70, 55], attenuation_db: 5}
stages:
  - packets: 1000
    traffic: {source: {out: 100}, sink: {in: 100}}
controller: mb1
