"""What comes from outside, read bounded and strict: errors, files, world files, Nav2 maps.

- :mod:`.errors`: the one-line errors a user gets for a bad file, field or token;
- :mod:`.files`: bounded, strict reading of files, JSON and YAML (its limits, strict JSON,
  strict YAML), and atomic writing;
- :mod:`.world`: a grid world and its parts (the sides of the game, the board), and the
  one place a world is built from them;
- :mod:`.fields`: a YAML document's fields with their positions, read one by one;
- :mod:`.world_file`: ``surveillance-world/1`` grid-world files (:mod:`.world_dump` writes them);
- :mod:`.nav2_map`: a Nav2 / map_server map and its overlay, made a grid world
  (:mod:`.occupancy_map` reads the map and down-samples it);
- :mod:`.inputs`: the one place the command line and the nodes load every input.
"""
