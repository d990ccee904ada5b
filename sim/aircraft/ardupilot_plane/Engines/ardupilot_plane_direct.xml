<?xml version="1.0"?>
<!-- ardupilot_plane_direct: thrust passed straight from the (zero-power) engine (skyform; CC0-1.0). -->
<direct name="ardupilot_plane_direct">
</direct>
