<?xml version="1.0" encoding="UTF-8"?>
<component type="desktop-application">
  <id>io.github.faceedit.FaceEdit</id>
  <name>FaceEdit</name>
  <summary>Fit a 3D face model to one photo and edit its expression and pose</summary>
  <metadata_license>CC0-1.0</metadata_license>
  <project_license>MIT</project_license>
  <description>
    <p>FaceEdit detects facial landmarks, fits the ICT-FaceKit face model with adaptive
    contour fitting, and lets you edit the expression with FACS sliders.</p>
  </description>
  <launchable type="desktop-id">faceedit.desktop</launchable>
</component>
