"""The world outside the domain core: readers, scene files, the demonstration generator, drawing and the ``knowledge`` CLI."""
