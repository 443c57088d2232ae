"""The "usual way" baseline: a traversability costmap, A* and regulated pure pursuit (numpy)."""
