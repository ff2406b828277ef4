<?xml version="1.0" encoding="UTF-8"?>
<!-- A sample in the vicalib layout EndoMapper uses, written from the format description. -->
<rig>
  <camera>
    <camera_model name="" index="0" serialno="-1" type="calibu_fu_fv_u0_v0" version="9">
      <width> 1440 </width>
      <height> 1080 </height>
      <right> [ 1; 0; 0 ] </right>
      <down> [ 0; 1; 0 ] </down>
      <forward> [ 0; 0; 1 ] </forward>
      <params> [ 717.2; 717.5; 735.3; 552.7 ] </params>
    </camera_model>
    <pose> [ 1; 0; 0; 0; 0; 1; 0; 0; 0; 0; 1; 0 ] </pose>
  </camera>
</rig>
