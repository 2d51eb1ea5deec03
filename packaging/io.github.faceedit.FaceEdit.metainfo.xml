<?xml version="1.0" encoding="UTF-8"?>
<component type="desktop-application">
  <id>io.github.faceedit.FaceEdit</id>
  <name>FaceEdit</name>
  <summary>Fit a 3D face model to one photo and edit its expression and pose</summary>
  <metadata_license>CC0-1.0</metadata_license>
  <project_license>MIT</project_license>
  <developer_name>FaceEdit contributors</developer_name>
  <description>
    <p>FaceEdit detects the 68 facial landmarks of a photo, fits the ICT-FaceKit 3D face
    model to them with adaptive contour fitting, and lets you edit the expression with FACS
    sliders, frontalize the face and export the fitted mesh.</p>
    <p>The command line runs the same operations over whole data sets, on one machine or on a
    Dask cluster.</p>
  </description>
  <launchable type="desktop-id">io.github.faceedit.FaceEdit.desktop</launchable>
  <categories>
    <category>Graphics</category>
    <category>3DGraphics</category>
  </categories>
  <icon type="stock">io.github.faceedit.FaceEdit</icon>
  <url type="homepage">https://github.com/faceedit/faceedit</url>
  <screenshots>
    <screenshot type="default">
      <caption>A fitted face with its landmarks, the 3D view and the FACS sliders</caption>
      <image>https://raw.githubusercontent.com/faceedit/faceedit/main/docs/screenshot.png</image>
    </screenshot>
  </screenshots>
  <content_rating type="oars-1.1"/>
  <provides>
    <binary>faceedit</binary>
  </provides>
  <releases>
    <release version="0.1.0" date="2026-12-16"/>
  </releases>
</component>
