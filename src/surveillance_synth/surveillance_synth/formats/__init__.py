"""What comes from outside, read bounded and strict: errors, files, world files, Nav2 maps.

- :mod:`.errors`: the one-line errors a user gets for a bad file, field or token;
- :mod:`.bounded`: bounded, strict reading of JSON and YAML, atomic writing;
- :mod:`.world_file`: ``surveillance-world/1`` grid-world files (:mod:`.world_dump` writes them);
- :mod:`.nav2_map`: a Nav2 / map_server map and its overlay, made a grid world
  (:mod:`.occupancy_map` reads the map and down-samples it);
- :mod:`.world_parts`: what both share: YAML fields with positions, the sides of the game,
  and the one place a world is built from its parts;
- :mod:`.loaders`: the one place the command line and the nodes load every input.
"""
