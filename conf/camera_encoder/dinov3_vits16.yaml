name: dinov3_vits16
