"""The Panda3D app shell: scene flow, HUD, avatar, audio, rewards and the mini-game host."""
