export { WebGLRenderer, Scene, PerspectiveCamera, BufferGeometry, BufferAttribute, Mesh, MeshPhongMaterial, MeshBasicMaterial, AmbientLight, DirectionalLight, Color, Points, PointsMaterial, SphereGeometry, Group, Vector3, Box3, Sphere, DoubleSide, FrontSide } from 'three';
export { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
