# Env 1.3 — designed to defeat MB-2.
# The source and the swarm start inside a small room of thick (100 dB) walls whose only opening,
# 1.6 m wide, is at the apex of a funnel facing the sink. MB-1 and MB-3 head for the sink, slide
# along the funnel's oblique walls into the opening and relay through it. MB-2's wall reaction holds it 1.5 m from every wall, so it orbits
# inside the room and cannot pass an opening narrower than twice that.
name: env-1.3
label: "1.3"
description: source and swarm in a 100 dB walled room whose funnel ends in a 1.6 m opening toward the sink
steps: 50000
arena: {width: 100, height: 100}
swarm: {size: 8, start: {center: [16, 50], radius: 4}}
nodes:
  - {id: source, position: [20, 50]}
  - {id: sink, position: [80, 50]}
walls:
  - {polyline: [[34, 49.2], [28, 42], [28, 38], [8, 38], [8, 62], [28, 62], [28, 58], [34, 50.8]],
     attenuation_db: 100}
stages:
  - packets: 1000
    traffic: {source: {out: 100}, sink: {in: 100}}
controller: mb1
